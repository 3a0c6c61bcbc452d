"""Reading and writing: drive CSVs, profile and segment CSVs, rosbag2 MCAP bags.

The only stage that touches files. The identifiers never import it; the command line,
the demo and the nodes choose an input here and hand the core plain arrays.
"""
