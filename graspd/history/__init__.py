"""The execution log: every grasp execution as one row of an SQLite database (docs/history.md).

``schema`` holds the versioned table definition, ``log`` the database (open, record, query,
summarise), ``learn`` fits the learned ranking from it.
"""
