"""The operator's console: a web page, a REST API and a websocket over a running or finished
mission (`bnmrta serve`, `bnmrta run --serve`, `bnmrta launch --serve`).

- `view`: the state a viewer sees, folded from events and true poses (pure);
- `hub`, `feed`: that state shared with the web server; frames from a run's world and monitor;
- `source`: what the web application reads and where its requests go;
- `simulated`, `live`, `join`, `replay`: the sources (a paced simulation, the live world
  process, a console joining a running team, a finished report);
- `dispatch`: validated run-time requests to the team through one `RequestSender`;
- `auth`, `app`, `server`: the bearer token, the FastAPI application, uvicorn on a thread;
- `static/`: the page (plain HTML, CSS and JavaScript: no build step, no CDN).
"""

import warnings

# FastAPI's own import of OpenTelemetry warns about a module OpenTelemetry renamed: not ours to
# act on, and a command's one-line error must stay one line.
warnings.filterwarnings("ignore", message=r"The opentelemetry\._logs module is deprecated",
                        category=DeprecationWarning)
