"""ipm_eval package."""
