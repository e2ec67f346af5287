"""Extended Behaviour Trees: nodes, results, state protocol, the two engines, tracing.

* Trees are immutable data (:mod:`edlc.xbt.nodes`); leaves are registered functions
  (:mod:`edlc.xbt.leaves`).
* :class:`Interpreter` (:mod:`edlc.xbt.reference`) is the per-agent reference engine, the
  specification; :class:`BatchedEvaluator` (:mod:`edlc.xbt.batched`) ticks all agents at once
  with the same results; :func:`make_evaluator` (:mod:`edlc.xbt.engines`) picks one by swarm size.
* Semantics (memory, reactive composites and halts, parallel policies, resets, q_choice
  learning, plan ranking, randomness; py_trees and BehaviorTree.CPP compared):
  ``docs/xbt-semantics.md``. BT.CPP XML trees are imported by :mod:`edlc.xbt.io.btcpp`.
"""

from edlc.xbt.batched import BatchedEvaluator, QTable
from edlc.xbt.engines import (
    AUTO_THRESHOLD,
    ENGINE_MODES,
    Engine,
    ReferenceSwarm,
    make_evaluator,
)
from edlc.xbt.errors import TreeFileError, UnknownLeafError, XbtError
from edlc.xbt.leaves import LEAF_KINDS, LeafKind, LeafRegistry, LeafSpec
from edlc.xbt.nodes import (
    Action,
    Choice,
    Condition,
    Decorator,
    ExternalChoice,
    Negate,
    Node,
    Parallel,
    Plan,
    QChoice,
    Repeat,
    Result,
    Retry,
    Sequence,
    Status,
    SuppressFailure,
    Timeout,
    Until,
    When,
    iter_nodes,
    node_ids,
)
from edlc.xbt.reference import AgentMemory, Interpreter
from edlc.xbt.state import BatchedContext, DictState, State
from edlc.xbt.trace import BatchTracer, ListTracer, Tracer, TraceRecord

__all__ = [
    "AUTO_THRESHOLD",
    "ENGINE_MODES",
    "LEAF_KINDS",
    "Action",
    "AgentMemory",
    "BatchTracer",
    "BatchedContext",
    "BatchedEvaluator",
    "Choice",
    "Condition",
    "Decorator",
    "DictState",
    "Engine",
    "ExternalChoice",
    "Interpreter",
    "LeafKind",
    "LeafRegistry",
    "LeafSpec",
    "ListTracer",
    "Negate",
    "Node",
    "Parallel",
    "Plan",
    "QChoice",
    "QTable",
    "ReferenceSwarm",
    "Repeat",
    "Result",
    "Retry",
    "Sequence",
    "State",
    "Status",
    "SuppressFailure",
    "Timeout",
    "TraceRecord",
    "Tracer",
    "TreeFileError",
    "UnknownLeafError",
    "Until",
    "When",
    "XbtError",
    "iter_nodes",
    "make_evaluator",
    "node_ids",
]
