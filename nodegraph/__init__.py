"""nodegraph: typed nodes, incremental evaluation and graph documents.

The engine knows nothing of animation; node packs register their types with it."""

from .commands import Command
from .context import CancelToken, Context
from .declare import GLOBAL, LOCAL, Input, Keying, NodeType, Output, Param, window
from .errors import (
    Cancelled,
    ConnectionRefused,
    EvaluationError,
    GraphFormatError,
    NodeError,
    NodeFailure,
    NodeGraphError,
    ParamError,
)
from .fileio import atomic_open, atomic_write, file_identity
from .graph import Graph, NodeInstance
from .keyed import Keyed, KeyParts
from .registry import Registry, default_registry

__all__ = [
    "Command", "CancelToken", "Context", "GLOBAL", "LOCAL", "Input", "Keying", "NodeType",
    "Output", "Param", "window", "Cancelled", "ConnectionRefused", "EvaluationError",
    "GraphFormatError", "NodeError", "NodeFailure", "NodeGraphError", "ParamError",
    "atomic_open", "atomic_write", "file_identity", "Graph", "NodeInstance", "Keyed",
    "KeyParts",
    "Registry", "default_registry",
]
