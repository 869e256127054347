"""The real-hardware backend's parts (DESIGN §6): camera readers so far; the robot server protocol,
safety and teleop devices are issue #14's remaining items."""
