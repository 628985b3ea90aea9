"""The learned constraint graph, laid out by subtask so that it reads at 50 actions.

Each STTC is drawn as an arrow ``u -> v`` read "u <relation> v" with one of the seven
base relations (before, meets, overlaps, starts, during, finishes, equals): an inverse
relation is drawn as its converse on the turned pair, so that "b after a" appears as
``a -> b`` labelled before.

**Layout** (deterministic; sizes in inches, one data unit is one inch of the figure):

* Every subtask is a box of its own, the boxes stacked top-down in a topological order
  of the subtask precedences (ties by index). Inside a box, the actions of each hand
  sit in a row of their own (the lane; the hands given, else the hand seen doing the
  action most), in the order of their mean starts: an action is never left of one
  that starts before it, so time runs left to right across the lanes.
* Actions are boxes sized to their names, so names cannot overlap; the relation labels
  of the arrows are placed along their arrows where they hit no name and no other
  label.
* Within a subtask, the arrows that tie it (every relation but before) are solid and
  labelled; before-arrows are dashed and unlabelled, and left out where a chain of the
  subtask's other arrows already puts the one end before the other start.
* Between subtasks, every STTC orders the two apart (else they would be one subtask):
  they are left to the precedences, thick arrows down the left margin, implied ones
  (S1 before S3 when S1 before S2 before S3) left out. :mod:`pipeline.plots.matrix`
  shows every STTC.

The modules: :mod:`~pipeline.plots.graph.style` (colours, sizes, measuring text),
:mod:`~pipeline.plots.graph.order` (subtasks, rows and starts read off the model),
:mod:`~pipeline.plots.graph.cluster` (one subtask's box),
:mod:`~pipeline.plots.graph.layout` (the stack of boxes and the precedences),
:mod:`~pipeline.plots.graph.arrows` (arrow curves and label spots),
:mod:`~pipeline.plots.graph.legend` and :mod:`~pipeline.plots.graph.drawing` (the figure).
"""

from __future__ import annotations

from pipeline.plots.graph.arrows import place_labels
from pipeline.plots.graph.drawing import constraint_graph_figure
from pipeline.plots.graph.layout import GraphLayout, graph_layout
from pipeline.plots.graph.order import (
    BASE,
    display_edge,
    lanes_of,
    stack_order,
    start_key,
    subtasks_of,
)
from pipeline.plots.graph.style import RELATION_COLOURS, Box, palette, text_width

__all__ = [
    "BASE",
    "RELATION_COLOURS",
    "Box",
    "GraphLayout",
    "constraint_graph_figure",
    "display_edge",
    "graph_layout",
    "lanes_of",
    "palette",
    "place_labels",
    "stack_order",
    "start_key",
    "subtasks_of",
    "text_width",
]
