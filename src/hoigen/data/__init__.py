"""Training data: the embedded procedural HOI corpus (`synth`) and its statistics (`stats`)."""
