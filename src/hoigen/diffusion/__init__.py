"""Conditional motion diffusion (paper §4, supplement §B.1): one transformer denoiser
(`denoiser`), the x0 / L1 / cosine objective and diffusers schedulers (`schedule`), inpainting
sampler with guidance (`sampler`), the four models as configurations (`models`), checkpoints
(`checkpoint`), training with exact resume and DDP (`trainer`) and the sampling API (`api`).
"""
