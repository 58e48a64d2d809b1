-- wrk script of bench-api (tests/bench/api.sh): GET requests over a list of paths, round robin, with
-- a bearer token when one is given; at the end one "key value" line per figure into a file, so the
-- shell reads numbers rather than wrk's human-readable summary.
-- Environment: TP_BENCH_PATHS  file of request paths, one a line (each thread starts at its own line,
--                              so that two threads do not ask for the same rows in step)
--              TP_BENCH_TOKEN  bearer token (empty or unset: no Authorization header)
--              TP_BENCH_OUT    file written by done()
local token = os.getenv("TP_BENCH_TOKEN")
local reqs, n, i = {}, 0, 0
local thread_no = 0

function setup(thread)
  thread_no = thread_no + 1
  thread:set("start", thread_no)
end

function init(args)
  if token and token ~= "" then wrk.headers["Authorization"] = "Bearer " .. token end
  -- requests formatted once: request() only hands out the next one
  for line in io.lines(os.getenv("TP_BENCH_PATHS")) do
    if line ~= "" then
      n = n + 1
      reqs[n] = wrk.format("GET", line)
    end
  end
  if n == 0 then error("no paths in " .. tostring(os.getenv("TP_BENCH_PATHS"))) end
  i = ((start or 1) * 7919) % n
end

function request()
  i = i % n + 1
  return reqs[i]
end

function done(summary, latency, requests)
  local f = assert(io.open(os.getenv("TP_BENCH_OUT"), "w"))
  local e = summary.errors
  f:write(string.format("requests %d\nduration_us %d\nbytes %d\n", summary.requests, summary.duration, summary.bytes))
  f:write(string.format("p50_us %d\np99_us %d\nmax_us %d\n", latency:percentile(50), latency:percentile(99), latency.max))
  f:write(string.format("err_connect %d\nerr_read %d\nerr_write %d\nerr_status %d\nerr_timeout %d\n",
    e.connect, e.read, e.write, e.status, e.timeout))
  f:close()
end
