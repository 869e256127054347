"""The human's seat: the operators (scripted, teleop devices), the success classifier and the human success key
(docs/design.md §2.4, §6)."""
