"""The application: from ``params/`` to ``reports/report.html``.

It reads the YAML parameters (``schema`` checks every file, ``params`` builds the one typed
``Setup``, ``grid`` the study's points, ``memory`` the plan's estimate against the stated
limit), executes the notebooks with papermill (``driver``), writes their results atomically
(``artifacts``), records runs for the Rerun viewer (``recording``), draws the report's tables
and figures (``report``) and exports the report to one offline HTML file (``htmlexport``). It
builds on the library (``armlib.arm``, ``armlib.filters``, ...), which never imports anything
from here; matplotlib, rerun, papermill and nbconvert are imported only in this package.
"""
