"""bt-assembly: composite peg-in-hole skills as py_trees behaviour trees over a MuJoCo cell.

Layers (data flows one way, no module imports from a layer above it):

``bt_assembly.config``  YAML loading with line numbers and field validation (no MuJoCo).
``bt_assembly.control`` the pure hybrid force-motion law, differential IK, the 500 Hz loop
                        and the plant interface it drives (``control/plant.py``).
``bt_assembly.sim``     the cell (MjSpec composition), scenarios, sensors and noise, and the
                        cell as a plant (``sim/plant.py``); imports control's interface and
                        pure math, never the loop.
``bt_assembly.skills``  conditions, invariant decorators, action leaves, registry, YAML loader.
``bt_assembly.learn``   gymnasium environments, residual SAC training, compact policies.
``bt_assembly.cli``     the ``bt-assembly`` command.
"""

__version__ = "0.1.0"
