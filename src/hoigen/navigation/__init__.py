"""The navigation module of the learned generator: the navigation diffusion model walking a
planned path in chained windows (hoigen.navigation.walk)."""
