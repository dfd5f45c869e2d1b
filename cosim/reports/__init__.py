"""Reports: tables and figures made from the rows of a study."""
