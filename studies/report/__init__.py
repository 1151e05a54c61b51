"""A study's report (`build.build_report`): its data read back, tables, statistics, figures and report.html."""
