"""Reading a run: figures of merit (:mod:`.metrics`), funnel exits from data (:mod:`.exits`), which component
plays which role (:mod:`.roles`) and the figures (:mod:`.plots`). See docs/architecture.md."""
