"""Typed evaluation records: what the simulator's closed-loop trials write and the reports
read, and the scoring of models on logged data. Plain data and numbers: this package never
imports the simulator, and the reports (:mod:`pipeline.reports`) only draw and write."""
