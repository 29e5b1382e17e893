"""The engine's error types: one per kind of refusal, each with a message a user can act on."""

from __future__ import annotations

from dataclasses import dataclass


class NodeGraphError(Exception):
    """Base of every error the engine raises on purpose."""


class NodeError(NodeGraphError):
    """Raised by a node's compute for a user-facing failure (bad input, missing file)."""


class ConnectionRefused(NodeGraphError):
    """A link that would break the graph: type mismatch, unknown port, second input, cycle."""


class GraphFormatError(NodeGraphError):
    """A graph document that cannot be read; the message names the node and field at fault."""


class ParamError(NodeGraphError):
    """A parameter value of the wrong type, out of range, or not among the choices."""


class Cancelled(NodeGraphError):
    """An evaluation stopped on request; nothing half-done is kept."""


@dataclass(frozen=True)
class NodeFailure:
    """What a failed node keeps: shown on the node, printed with the node id."""

    node: str
    message: str
    traceback: str = ""
    upstream: str | None = None  # the failing ancestor, when this node did not run

    def __str__(self) -> str:
        return f"{self.node}: {self.message}"


class EvaluationError(NodeGraphError):
    """Requested outputs could not be produced; carries every failure."""

    def __init__(self, failures: list[NodeFailure]):
        self.failures = failures
        super().__init__("; ".join(str(f) for f in failures))
