"""The depth prior's data and evaluation: `depth_prior_data` renders the training pairs
(environment and procedural scenes), `depth_prior_eval` scores weights on the test split.
`scripts/train_depth_prior.sh` runs both around the trainer.
"""
