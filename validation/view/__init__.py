"""What people look at: the Rerun recording and viewer (:mod:`.rerun`), the HTML reports
(:mod:`.report`) and the matplotlib figures (:mod:`.plotting`)."""
