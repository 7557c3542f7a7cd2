"""Skills as py_trees subtrees: conditions, invariant decorators, action leaves, the node
registry and the YAML loader. Importing this package registers every built-in node type."""

from bt_assembly.skills import (  # noqa: F401  (each registers its node types)
    composites,
    conditions,
    decorators,
    entrance,
    motion_leaves,
    push,
    tilt_probe,
    touch,
)
