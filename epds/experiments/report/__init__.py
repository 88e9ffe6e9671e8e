"""``report.md``: every experiment's figure beside the paper's claims, judged on the data.

Every comparison with the paper is a :class:`~epds.experiments.claims.Claim` (a measured
interval against a threshold or another interval), so the report says what this run found,
with the numbers that decide, even where that contradicts the paper. A sentence that
explains a mechanism is written only where the measured quantities show it; otherwise the
report says what they show.

Modules: :mod:`.markdown` (cells and tables), :mod:`.section` (what every section is made
of), :mod:`.headline` and :mod:`.how_run` (the report's opening), one module per experiment
(``rmse_table`` ... ``gap``, each with its title and the thresholds its claims are judged
by), and :mod:`.assemble`, which writes them in order.
"""

from epds.experiments.report.assemble import markdown
from epds.experiments.report.headline import headline_rows

__all__ = ["headline_rows", "markdown"]
