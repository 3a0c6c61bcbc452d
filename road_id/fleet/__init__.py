"""Fleet processing: many drives on Dask into one segment database, merged per station.

See docs/fleet.md.
"""
