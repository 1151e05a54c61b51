"""summary.json (`summary.build_summary`) and each protocol's key results in it."""
