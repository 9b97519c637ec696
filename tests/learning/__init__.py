"""Learning the tables from records: formats, store, augmentation, EM and its reproduction."""
