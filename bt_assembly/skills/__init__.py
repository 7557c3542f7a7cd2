"""Skills as py_trees subtrees: conditions, invariant decorators, action leaves, the node
registry and the YAML loader. Importing this package registers every built-in node type."""
