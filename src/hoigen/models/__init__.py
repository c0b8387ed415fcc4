"""Shipped motion diffusion checkpoints, one folder per model (config.json + model.safetensors);
`hoigen models` lists them and `hoigen.diffusion.api.load(name)` reads them."""
