"""Defaults that ``--help`` shows, in a module free of numerical imports.

The CLI builds its options (and their shown defaults) when ``arcollide
--help`` lists the commands; importing the library modules these values
belong to would bring numpy and more into every start-up. Those modules
import them from here.
"""

SATURATION_MARGIN = 0.02
"""A joint is at its limit where ``|tau| >= (1 - margin) tau_max``. 2 % of the limit: twenty times the
torque noise of the simulated drives (0.1 % of the limit) and above the 1 % a current-limited drive
typically holds its limit to, yet far above the few N m a contact has to add to cross a detector's
threshold."""

SATURATION_HOLD_S = 0.3
"""Default hold of the saturation condition, s. The observer forgets with time constant 1/K (10-40 ms at
the gains tune searches), the rate filter with T (10-20 ms), and the controller catches up its lag at
its bandwidth (about 0.1 s at 8 Hz). On the simulated AR10 with its base drive limited to 18 or 22 N m
(three trajectories; gains 25, 50 and 100/s; no gate, or a target gate held 0.05 or 0.3 s), every
rate or residual sample over 1.2 x the same motion's maximum without the limit came at most 0.21 s
after the drive left it."""
