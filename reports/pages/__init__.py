"""The pages of a run: the summary tables' plots, report.html and its build."""
