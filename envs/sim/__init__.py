"""MuJoCo simulation core: MJCF parts, the Cartesian controller and offscreen rendering (DESIGN §2.1-2.2)."""
