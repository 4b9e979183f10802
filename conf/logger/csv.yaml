# TorchRL CSVLogger: scalars under <run dir>/logs/<exp>/scalars/*.csv.
backend: csv
