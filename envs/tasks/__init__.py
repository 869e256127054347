"""Tasks: scene, randomization, success test, progress measure and scripted expert (DESIGN §2.1, §2.4)."""
