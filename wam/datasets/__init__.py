"""Robot datasets in and out of the episode store (`wam data import|export`).

    errors.py          DatasetError: bad input, naming the file, the feature and the episode
    keymap.py          the key map (YAML and flags): which source key is which array, units
    rotations.py       a recorded state -> our proprio (EE position, rotation 6D, gripper)
    video.py           video decoding and encoding with imageio-ffmpeg's ffmpeg binary
    source.py          what a readable dataset offers the importer (Source, SourceArray)
    lerobot_source.py  reading a LeRobot v3.0 folder
    replay_source.py   reading a diffusion_policy / ManiFeel zarr replay buffer
    plan.py            which source key becomes which store array, checked before any write
    convert.py         one episode's source arrays -> the store's arrays
    importer.py        `wam data import`: detect, plan, convert, write the store
    lerobot_stats.py   LeRobot's feature statistics (meta/stats.json, the episodes table)
    lerobot_export.py  `wam data export`: an episode store as a LeRobot v3.0 folder
    atomic.py          outputs appear whole or not at all
    commands.py        the `wam data` click group

No torch: everything here runs on numpy, pyarrow, zarr and an ffmpeg subprocess. Formats,
conventions, the key map and the errors are described in docs/data.md.
"""
