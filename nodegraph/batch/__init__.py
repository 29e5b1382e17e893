"""Batch and farm evaluation: one template over many shots on Dask (`rotograph batch`).

shots (CSV or folder -> per-shot overrides), tasks (what a worker runs), store (shared
pickle-free result cache keyed like the engine's), chunking (a shot's keyed nodes split
across workers), manifest (what was written; resume), runner (cluster, progress, table)."""

from .value_codec import Uncodable, register_codec, register_dataclass

__all__ = ["Uncodable", "register_codec", "register_dataclass"]
