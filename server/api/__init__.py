"""The HTTP API under /api: accounts, trials with their events, frames and failure modes, metrics, batches."""
