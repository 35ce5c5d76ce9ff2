"""MLflow tracking, below the sweeps (wam.sweep) and the commands that record runs (`wam train
--tracking-uri`, `wam latency --experiment`), above training (wam.train):

    store       opening a tracking store safely (an embedded sqlite store migrated once under a
                lock, fail-fast remotes), which store a command uses
    runs        one experiment's runs in the schema of wam.schema: create, log, read back
    standalone  a stand-alone `wam train` trial run (a wam.train Callback)

Importing the package loads none of them (the report reads a store without training code).
"""
