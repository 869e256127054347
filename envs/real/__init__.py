"""The real-hardware backend's parts (DESIGN §6): camera readers (`cameras`) and safety checks
(`safety`) so far; the Robot/Camera seam, the robot server protocol and `backend="real"` are issue #14's
remaining items."""
