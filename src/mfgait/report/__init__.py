"""Reports and evaluations of studies: figures, an HTML page, and the thesis's Sec. 6.2.3 evaluation.

Built from a study database alone (``mfgait report``), or by running trials (``mfgait evaluate``).
"""
