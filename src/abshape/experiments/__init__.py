"""The paper's experiments: configs, runner, results, statistics, plots and reports."""
