"""The dataset on disk: schema, shards, manifest, card, summary, splits.

Knows no rig and no model: it reads and writes rows, whoever made them."""
