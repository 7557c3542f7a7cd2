"""Skills as py_trees subtrees: conditions, invariant decorators, action leaves, the node
registry and the YAML loader. Importing this package registers every built-in node type."""

from bt_assembly.skills import actions, composites, conditions, decorators  # noqa: F401,E402
