"""What runs: actor and learner, their transport, the trainer, Ray actors, rollouts and evaluation, metrics and reports
(docs/design.md §3.5, §5, §9)."""
