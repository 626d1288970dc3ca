"""The study: experiments as data, metrics, results folders, figures and the reproduction."""
