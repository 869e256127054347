"""The real-hardware backend (DESIGN §6): robot server protocol v1 (`protocol`), the server over an arm's
driver (`server`), its client (`client`), the real world (`world`), camera readers (`cameras`), safety
(`safety`), and `python -m envs.real.sim_server` (the MuJoCo sim over the protocol, for loopback)."""
