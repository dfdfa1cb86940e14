"""Per-process tables built once in the batch forkserver, so every forked worker inherits them.

``inkproof batch`` starts its workers from a forkserver that imports the pipeline once
(``batch._PRELOAD``); importing this module there also builds the split-sum DFG table (~0.75 s of
float64 quadrature, ``dfg.dfg_table``), which every worker would otherwise compute again on its
first metallic job — at 16 A6 jobs on 2 cores that was a fifth of a worker's time.
"""

from inkproof.gloss import dfg

dfg.dfg_table()
