# Times lme4's glmer on a table, fit only (the data read and factors made before the clock):
#   Rscript lme4_glmer.R DATA.csv "FORMULA" [RUNS]
# Prints each run's elapsed seconds and the median; lme4's defaults (nAGQ = 1, its optimizers
# and tolerances), sum-to-zero contrasts as `analysis mixed` codes factors.
suppressPackageStartupMessages(library(lme4))
options(contrasts = c("contr.sum", "contr.poly"))
args <- commandArgs(trailingOnly = TRUE)
d <- read.csv(args[1], colClasses = "character")
f <- as.formula(args[2])
runs <- if (length(args) >= 3) as.integer(args[3]) else 5
vars <- all.vars(f)
response <- vars[1]
d[[response]] <- as.integer(d[[response]])
for (v in vars[-1]) d[[v]] <- factor(d[[v]], levels = sort(unique(d[[v]]), method = "radix"))
times <- numeric(runs)
for (i in seq_len(runs)) {
  times[i] <- system.time(m <- glmer(f, data = d, family = binomial))[["elapsed"]]
  cat(sprintf("run %d: %.3f s\n", i, times[i]))
}
cat(sprintf("median %.3f s; logLik %.6f\n", median(times), as.numeric(logLik(m))))
