"""jigsawbot: a robot work cell that assembles jigsaw puzzle pieces with vision,
position and force feedback, after G. Burdea, *Two piece jig saw puzzle robot assembly
with vision, position and force feedback* (NYU RR 107/1987).

Layers (see DESIGN.md): units/frames -> paper -> geometry -> vision / hardware ->
assembly -> sim -> experiments -> cli. The controller (`assembly`) and `vision` never
import the simulator.
"""

__version__ = "0.1.0"
