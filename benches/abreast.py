"""Writes a formation of N robots in a line abreast on the Fig. 4 centre path (world
offsets 0.5 m apart, one shared path program), the same file as the `generated`
formations of benches/simulation.rs, for the memory and many-robot measurements of
docs/performance.md:

    python benches/abreast.py 10000 > /tmp/abreast-10000.formation
    /usr/bin/time -v formation simulate /tmp/abreast-10000.formation --out /tmp/a.csv

t_end = 10 with 101 output samples (output step 0.1).
"""

import math
import sys


def abreast(n: int, k1: float = 2.0, k2: float = 1.0, eps: float = 0.5) -> str:
    out = [f'formation "abreast-{n}"', "path center(s) = (0.1*s - 3.5, 0.5*cos(0.1*s))"]
    for j in range(n):
        lateral = 0.5 * (j - 0.5 * n)
        x = -4.0 + 0.4 * math.sin(j * 0.7)
        y = 0.5 + lateral + 0.8 * math.cos(j * 1.3)
        out.append(f"robot r{j} {{ path = center + world(0, {lateral}); start = ({x!r}, {y!r}, pi/4) }}")
    out.append(f"controller kinematic {{ k1 = {k1}; k2 = {k2}; gamma = 1 }}")
    out.append(
        f"sync {{ eps_omega = {eps}; omega0(t) = 5; kappa1 = 0.5; kappa2 = 2; kappa3 = 0.5; "
        "weights = identity; s_start = 2 }"
    )
    out.append("simulate { t_end = 10; output_step = 0.1 }")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    sys.stdout.write(abreast(int(sys.argv[1]) if len(sys.argv) > 1 else 100))
