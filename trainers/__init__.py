"""Thin command-line trainers joining `envs` and `harc_marl` (DESIGN §1)."""
