"""One two-piece assembly in the simulated cell, with a known 3 degree vision error added
(the paper's experiment), and what came of it.

    .venv/bin/python examples/03_assemble_in_the_cell.py
"""

import logging

from jigsawbot.experiments.run import run_assembly

# The library prints nothing by itself; this shows its progress lines as it goes.
logging.basicConfig(level=logging.WARNING, format="%(message)s")
logging.getLogger("jigsawbot").setLevel(logging.INFO)

result = run_assembly(seed=4, rot_error_deg=3.0, out_dir="out/example-assembly")
print("success:", result["success"], result["failure_reason"] or "")
print(f"position error {result['position_error_mm']:.3f} mm, rotation error {result['rotation_error_deg']:.3f} deg")
print(f"elbow hit: {result['elbow_hit']}, rotation error removed by it: {result['rotation_error_removed']}")
print(f"peak horizontal force {result['peak_horizontal_force_n']:.2f} N, slipped: {result['slipped']}")
for phase in result["phases"]:
    print(f"  {phase['name']:15s} {phase['start_s']:6.1f} -> {phase['end_s']:6.1f} s  {phase['outcome']}")
print("force history and images in out/example-assembly/")
