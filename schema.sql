-- tetrapacs index schema (SQLite; portable SQL so that a PostgreSQL backend can apply it too).
-- Applied at start-up by the index module; PRAGMA user_version records the version applied.
-- Times are Unix seconds (REAL). Paths are relative to the data directory.
-- Version 1: patients, studies, series, instances (issue 2). Later versions add jobs, results,
-- access_log and tokens (scheduler, REST API) as new tables; a migration step is one block.
-- Version 2: instances.hash of new rows is XXH3-128 (32 hex digits) instead of SHA-256 (64 hex
-- digits). Migration from 1: nothing to rewrite; rows written by version 1 keep their SHA-256 and
-- the length tells the two apart (a duplicate is compared byte for byte with the stored file
-- before it counts as identical, whatever the hash; see server/store.h).
-- Version 3: no table changes; the order of the writes changed (a new instance's file is named
-- and its row committed while its data is still being fsynced; a replacement goes to the other
-- name, <sop>.r.dcm or <sop>.dcm). Recovery after a crash of a version-2 binary keeps version 2's
-- rule (a row whose file differs is updated to the file), see server/recover.h.
-- Version 4: jobs, results, result_files and access_log (the job queue, server/jobq.h).
-- Migration from 3: new tables only.
-- Version 5: tokens (the REST API's bearer tokens, server/auth.h); access_log.token_name;
-- instances.pixel_spacing and instances.image_orientation (a series' geometry for the API).
-- Migration from 4: the new table here, the new columns by the ALTER TABLE steps of
-- idx_sqlite.c's migrations[] (SQLite has no ADD COLUMN IF NOT EXISTS); older rows get ''/NULL.
-- Version 6: series.urgency and series.wanted_at (a study's Requested Procedure Priority and
-- requested time, read at ingest), jobs.urgency and jobs.wanted_at (copied from the series when
-- a job is queued; the scheduler's deadline, docs/scheduler.md). Migration from 5: the four
-- columns by the same ALTER TABLE steps; older rows get '' and NULL (no urgency, no time: a job
-- ordered as before).

CREATE TABLE IF NOT EXISTS patients (
  pk            INTEGER PRIMARY KEY,
  patient_id    TEXT NOT NULL DEFAULT '',     -- (0010,0020)
  patient_name  TEXT NOT NULL DEFAULT '',     -- (0010,0010)
  UNIQUE (patient_id, patient_name)
);

CREATE TABLE IF NOT EXISTS studies (
  pk                INTEGER PRIMARY KEY,
  study_uid         TEXT NOT NULL UNIQUE,     -- (0020,000D)
  patient_pk        INTEGER NOT NULL REFERENCES patients(pk),
  study_date        TEXT NOT NULL DEFAULT '', -- (0008,0020) YYYYMMDD
  study_description TEXT NOT NULL DEFAULT '', -- (0008,1030)
  accession_number  TEXT NOT NULL DEFAULT '', -- (0008,0050)
  created_at        REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS studies_patient ON studies(patient_pk);
CREATE INDEX IF NOT EXISTS studies_date ON studies(study_date);
CREATE INDEX IF NOT EXISTS studies_accession ON studies(accession_number);

CREATE TABLE IF NOT EXISTS series (
  pk                 INTEGER PRIMARY KEY,
  series_uid         TEXT NOT NULL UNIQUE,    -- (0020,000E)
  study_pk           INTEGER NOT NULL REFERENCES studies(pk),
  modality           TEXT NOT NULL DEFAULT '', -- (0008,0060)
  series_number      INTEGER,                 -- (0020,0011)
  series_description TEXT NOT NULL DEFAULT '', -- (0008,103E)
  state              TEXT NOT NULL DEFAULT 'receiving' CHECK (state IN ('receiving', 'stable')),
  last_instance_at   REAL NOT NULL,           -- time the last instance was stored
  stable_at          REAL,                    -- when it last became stable (NULL while receiving)
  instance_count     INTEGER NOT NULL DEFAULT 0,
  urgency            TEXT NOT NULL DEFAULT '', -- (0040,1003) STAT/HIGH/ROUTINE/MEDIUM/LOW, '' none
  wanted_at          REAL                      -- requested time (0040,0002/0003), Unix s; NULL none
);
CREATE INDEX IF NOT EXISTS series_study ON series(study_pk);
-- The stable-series sweep: receiving series ordered by age.
CREATE INDEX IF NOT EXISTS series_receiving ON series(state, last_instance_at);

CREATE TABLE IF NOT EXISTS instances (
  pk                  INTEGER PRIMARY KEY,
  sop_uid             TEXT NOT NULL UNIQUE,   -- (0008,0018)
  series_pk           INTEGER NOT NULL REFERENCES series(pk),
  sop_class_uid       TEXT NOT NULL,          -- (0008,0016)
  transfer_syntax_uid TEXT NOT NULL,          -- (0002,0010) as received
  instance_number     INTEGER,                -- (0020,0013)
  image_position      TEXT,                   -- (0020,0032) as "x\y\z", NULL if absent
  rows                INTEGER,                -- (0028,0010)
  columns             INTEGER,                -- (0028,0011)
  pixel_spacing       TEXT,                   -- (0028,0030) as "row\column" (mm), NULL if absent
  image_orientation   TEXT,                   -- (0020,0037) as six numbers "a\b\c\d\e\f", NULL if absent
  path                TEXT NOT NULL,          -- dicom/<study>/<series>/<sop>.dcm
  size                INTEGER NOT NULL,       -- bytes on disk
  hash                TEXT NOT NULL,          -- XXH3-128 of the file, 32 hex (version 1 rows: SHA-256, 64 hex)
  received_at         REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS instances_series ON instances(series_pk);

-- The job queue (server/jobq.h). One row per job; a retry is the same row back in 'queued'.
CREATE TABLE IF NOT EXISTS jobs (
  id               INTEGER PRIMARY KEY,
  series_uid       TEXT NOT NULL,
  profile          TEXT NOT NULL,
  params           TEXT NOT NULL DEFAULT '{}',  -- canonical JSON (proto/jobspec.h)
  state            TEXT NOT NULL DEFAULT 'queued'
                   CHECK (state IN ('queued', 'running', 'done', 'failed', 'cancelled')),
  class            TEXT NOT NULL DEFAULT 'auto' CHECK (class IN ('on-demand', 'auto')),
  attempts         INTEGER NOT NULL DEFAULT 0,  -- starts so far
  next_try_at      REAL NOT NULL DEFAULT 0,     -- a retry waits until then
  pid              INTEGER,                     -- the worker while running
  created_at       REAL NOT NULL,
  started_at       REAL,
  finished_at      REAL,
  input_last_at    REAL,                        -- the series' last_instance_at when it started
  exit_status      INTEGER,                     -- last worker exit (128+N: signal N)
  reason           TEXT NOT NULL DEFAULT '',
  stage            TEXT NOT NULL DEFAULT '',
  fraction         REAL NOT NULL DEFAULT 0,
  cancel_requested INTEGER NOT NULL DEFAULT 0,
  degraded         INTEGER NOT NULL DEFAULT 0,
  urgency          TEXT NOT NULL DEFAULT '',    -- the series' when queued ('' none)
  wanted_at        REAL                         -- the series' requested time when queued (NULL none)
);
CREATE INDEX IF NOT EXISTS jobs_state ON jobs(state, next_try_at);
CREATE INDEX IF NOT EXISTS jobs_series ON jobs(series_uid, profile);
-- one active job per (series, profile, params): a second request joins it
CREATE UNIQUE INDEX IF NOT EXISTS jobs_active ON jobs(series_uid, profile, params)
  WHERE state IN ('queued', 'running');

-- The result of the last successful job of each (series, profile).
CREATE TABLE IF NOT EXISTS results (
  series_uid    TEXT NOT NULL,
  profile       TEXT NOT NULL,
  job_id        INTEGER NOT NULL,
  params        TEXT NOT NULL DEFAULT '{}',
  created_at    REAL NOT NULL,
  input_last_at REAL NOT NULL,    -- computed from the instances up to this time
  stale         INTEGER NOT NULL DEFAULT 0,  -- a later instance arrived (still served, flagged)
  degraded      INTEGER NOT NULL DEFAULT 0,
  PRIMARY KEY (series_uid, profile)
);
CREATE TABLE IF NOT EXISTS result_files (
  series_uid TEXT NOT NULL,
  profile    TEXT NOT NULL,
  kind       TEXT NOT NULL,       -- mask | mesh | report
  path       TEXT NOT NULL,       -- results/<series>/<profile>/<name>, relative to the data dir
  size       INTEGER NOT NULL,
  hash       TEXT NOT NULL,       -- XXH3-128, 32 hex
  PRIMARY KEY (series_uid, profile, kind)
);

-- Every result request (the scheduler learns the call peaks from it).
CREATE TABLE IF NOT EXISTS access_log (
  id         INTEGER PRIMARY KEY,
  at         REAL NOT NULL,
  route      TEXT NOT NULL,
  series_uid TEXT NOT NULL DEFAULT '',
  profile    TEXT NOT NULL DEFAULT '',
  requester  TEXT NOT NULL DEFAULT '',
  status     INTEGER NOT NULL,
  bytes      INTEGER NOT NULL DEFAULT 0,
  latency_ms REAL NOT NULL DEFAULT 0,
  token_name TEXT NOT NULL DEFAULT ''   -- the name of the bearer token used ('' : none)
);
CREATE INDEX IF NOT EXISTS access_log_at ON access_log(at);

-- Bearer tokens of the REST API (server/auth.h). Only a hash of each token is kept.
CREATE TABLE IF NOT EXISTS tokens (
  id           INTEGER PRIMARY KEY,
  name         TEXT NOT NULL UNIQUE,
  role         TEXT NOT NULL CHECK (role IN ('read', 'admin')),
  hash         TEXT NOT NULL UNIQUE,      -- SHA-256 of the token, 64 hex digits
  created_at   REAL NOT NULL,
  revoked_at   REAL,                      -- NULL while valid
  last_used_at REAL
);

PRAGMA user_version = 6;
