"""What goes to disk: replay buffers and the 50/50 sampler, demonstrations, checkpoints, safe file IO
(docs/design.md §3.5)."""
