/* tp_idxfill: fills a tetrapacs index with N synthetic instances (test and benchmark tool).
 *
 * `tp_idxfill DATA_DIR N [SCHEMA_SQL]` creates DATA_DIR/index.sqlite through the project's schema.sql
 * (default: $TP_ROOT/schema.sql, else ./schema.sql), or extends an existing one, with N instance
 * rows in a realistic shape: studies of 10 series x 100 instances (1,000,000 = 1000 studies), one
 * patient per study, valid UIDs under a root made unique per run (so that a second run extends
 * rather than collides), paths dicom/<study>/<series>/<sop>.dcm, CT rows 512 x 512 with an image
 * position per slice, a 32-hex-digit hash (the XXH3-128 format), and series already 'stable'. No file is written: the rows
 * are what the benchmark's 1M-instance index needs. Fast: prepared statements, synchronous=OFF
 * while filling, one transaction per 100,000 instances.
 */
#include <errno.h>
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

enum { SERIES_PER_STUDY = 10, INSTANCES_PER_SERIES = 100, ROWS_PER_TX = 100000 };

static char *read_file(const char *path) {
  FILE *f = fopen(path, "rb");
  char *buf = NULL;
  long n;
  if (!f) return NULL;
  if (fseek(f, 0, SEEK_END) != 0 || (n = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0) goto fail;
  buf = malloc((size_t)n + 1);
  if (!buf || fread(buf, 1, (size_t)n, f) != (size_t)n) goto fail;
  buf[n] = '\0';
  fclose(f);
  return buf;
fail:
  free(buf);
  fclose(f);
  return NULL;
}

static int exec(sqlite3 *db, const char *sql) {
  char *msg = NULL;
  if (sqlite3_exec(db, sql, NULL, NULL, &msg) != SQLITE_OK) {
    fprintf(stderr, "tp_idxfill: %s: %s\n", sql[0] == '-' ? "schema" : sql, msg ? msg : "?");
    sqlite3_free(msg);
    return -1;
  }
  return 0;
}

static int step(sqlite3 *db, sqlite3_stmt *st) {
  int rc = sqlite3_step(st);
  sqlite3_reset(st);
  if (rc != SQLITE_DONE) {
    fprintf(stderr, "tp_idxfill: insert: %s\n", sqlite3_errmsg(db));
    return -1;
  }
  return 0;
}

int main(int argc, char **argv) {
  sqlite3 *db = NULL;
  sqlite3_stmt *ins_pat = NULL, *ins_study = NULL, *ins_series = NULL, *ins_inst = NULL;
  char path[4096], schema_path[4096], root[64], study[96], series[112], sop[128], rel[512];
  char hash[65], pos[64], pid_s[48], name[64], date[16];
  char *schema = NULL;
  long long n, done = 0;
  long studies = 0, series_n = 0, run_tag;
  int rc = 1;
  double now = (double)time(NULL);
  struct timespec t0, t1;

  if (argc < 3 || argc > 4 || (n = atoll(argv[2])) <= 0) {
    fprintf(stderr, "usage: tp_idxfill DATA_DIR N [SCHEMA_SQL]\n");
    return 2;
  }
  clock_gettime(CLOCK_MONOTONIC, &t0);
  if (argc == 4) snprintf(schema_path, sizeof schema_path, "%s", argv[3]);
  else if (getenv("TP_ROOT")) snprintf(schema_path, sizeof schema_path, "%s/schema.sql", getenv("TP_ROOT"));
  else snprintf(schema_path, sizeof schema_path, "schema.sql");
  if (!(schema = read_file(schema_path))) {
    fprintf(stderr, "tp_idxfill: cannot read %s: %s\n", schema_path, strerror(errno));
    goto fail;
  }
  if (mkdir(argv[1], 0755) != 0 && errno != EEXIST) {
    fprintf(stderr, "tp_idxfill: mkdir %s: %s\n", argv[1], strerror(errno));
    goto fail;
  }
  snprintf(path, sizeof path, "%s/index.sqlite", argv[1]);
  if (sqlite3_open(path, &db) != SQLITE_OK) {
    fprintf(stderr, "tp_idxfill: open %s: %s\n", path, sqlite3_errmsg(db));
    goto fail;
  }
  if (exec(db, "PRAGMA journal_mode=WAL") || exec(db, "PRAGMA synchronous=OFF") ||
      exec(db, "PRAGMA cache_size=-200000") || exec(db, schema))
    goto fail;
  if (sqlite3_prepare_v2(db, "INSERT INTO patients(patient_id, patient_name) VALUES (?, ?)", -1, &ins_pat, NULL) ||
      sqlite3_prepare_v2(db, "INSERT INTO studies(study_uid, patient_pk, study_date, study_description, "
                             "accession_number, created_at) VALUES (?, ?, ?, 'SYNTHETIC CT', ?, ?)", -1, &ins_study, NULL) ||
      sqlite3_prepare_v2(db, "INSERT INTO series(series_uid, study_pk, modality, series_number, series_description, "
                             "state, last_instance_at, stable_at, instance_count) "
                             "VALUES (?, ?, 'CT', ?, 'synthetic', 'stable', ?, ?, ?)", -1, &ins_series, NULL) ||
      sqlite3_prepare_v2(db, "INSERT INTO instances(sop_uid, series_pk, sop_class_uid, transfer_syntax_uid, "
                             "instance_number, image_position, rows, columns, path, size, hash, received_at) "
                             "VALUES (?, ?, '1.2.840.10008.5.1.4.1.1.2', '1.2.840.10008.1.2.1', ?, ?, 512, 512, ?, "
                             "525000, ?, ?)", -1, &ins_inst, NULL)) {
    fprintf(stderr, "tp_idxfill: prepare: %s\n", sqlite3_errmsg(db));
    goto fail;
  }
  /* A root unique to this run: time and pid under a private arc. */
  snprintf(root, sizeof root, "1.2.826.0.1.3680043.10.9999.%ld.%ld", (long)time(NULL), (long)getpid() % 100000);
  srand((unsigned)time(NULL) ^ (unsigned)getpid());
  run_tag = ((long)time(NULL) << 16) ^ (long)getpid();
  if (exec(db, "BEGIN")) goto fail;
  while (done < n) {
    double when = now - 86400.0 * (double)(rand() % 3650);
    time_t tw = (time_t)when;
    struct tm tm;
    sqlite3_int64 pat_pk, study_pk;
    gmtime_r(&tw, &tm);
    strftime(date, sizeof date, "%Y%m%d", &tm);
    snprintf(pid_s, sizeof pid_s, "SYN%lx-%ld", run_tag, studies);  /* unique across runs */
    snprintf(name, sizeof name, "SYNTHETIC^PATIENT%ld", studies);
    snprintf(study, sizeof study, "%s.%ld", root, studies + 1);
    sqlite3_bind_text(ins_pat, 1, pid_s, -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(ins_pat, 2, name, -1, SQLITE_TRANSIENT);
    if (step(db, ins_pat)) goto fail;
    pat_pk = sqlite3_last_insert_rowid(db);
    sqlite3_bind_text(ins_study, 1, study, -1, SQLITE_TRANSIENT);
    sqlite3_bind_int64(ins_study, 2, pat_pk);
    sqlite3_bind_text(ins_study, 3, date, -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(ins_study, 4, pid_s, -1, SQLITE_TRANSIENT);
    sqlite3_bind_double(ins_study, 5, when);
    if (step(db, ins_study)) goto fail;
    study_pk = sqlite3_last_insert_rowid(db);
    studies++;
    for (int s = 0; s < SERIES_PER_STUDY && done < n; s++) {
      long long left = n - done;
      int count = left < INSTANCES_PER_SERIES ? (int)left : INSTANCES_PER_SERIES;
      sqlite3_int64 series_pk;
      snprintf(series, sizeof series, "%s.%d", study, s + 1);
      sqlite3_bind_text(ins_series, 1, series, -1, SQLITE_TRANSIENT);
      sqlite3_bind_int64(ins_series, 2, study_pk);
      sqlite3_bind_int(ins_series, 3, s + 1);
      sqlite3_bind_double(ins_series, 4, when + 60.0 * s);
      sqlite3_bind_double(ins_series, 5, when + 60.0 * s + 60.0);
      sqlite3_bind_int(ins_series, 6, count);
      if (step(db, ins_series)) goto fail;
      series_pk = sqlite3_last_insert_rowid(db);
      series_n++;
      for (int i = 0; i < count; i++) {
        snprintf(sop, sizeof sop, "%s.%d", series, i + 1);
        snprintf(rel, sizeof rel, "dicom/%s/%s/%s.dcm", study, series, sop);
        snprintf(pos, sizeof pos, "-249.5\\-437.5\\%.1f", -766.5 + 2.5 * i);
        for (int k = 0; k < 32; k++) hash[k] = "0123456789abcdef"[rand() & 15];
        hash[32] = '\0';
        sqlite3_bind_text(ins_inst, 1, sop, -1, SQLITE_TRANSIENT);
        sqlite3_bind_int64(ins_inst, 2, series_pk);
        sqlite3_bind_int(ins_inst, 3, i + 1);
        sqlite3_bind_text(ins_inst, 4, pos, -1, SQLITE_TRANSIENT);
        sqlite3_bind_text(ins_inst, 5, rel, -1, SQLITE_TRANSIENT);
        sqlite3_bind_text(ins_inst, 6, hash, -1, SQLITE_TRANSIENT);
        sqlite3_bind_double(ins_inst, 7, when + 60.0 * s + 0.01 * i);
        if (step(db, ins_inst)) goto fail;
        if (++done % ROWS_PER_TX == 0 && (exec(db, "COMMIT") || exec(db, "BEGIN"))) goto fail;
      }
    }
  }
  if (exec(db, "COMMIT") || exec(db, "PRAGMA wal_checkpoint(TRUNCATE)")) goto fail;
  clock_gettime(CLOCK_MONOTONIC, &t1);
  printf("tp_idxfill: %lld instances in %ld studies, %ld series added to %s in %.1f s\n", done, studies,
         series_n, path, (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec));
  /* The index was closed cleanly: say so as tetrapacsd does at a clean stop, so that its first
   * start does not run crash recovery over rows that on purpose have no files. */
  snprintf(path, sizeof path, "%s/clean-shutdown", argv[1]);
  FILE *marker = fopen(path, "w");
  if (!marker || fclose(marker) != 0) {
    fprintf(stderr, "tp_idxfill: cannot write %s\n", path);
    goto fail;
  }
  rc = 0;
fail:
  sqlite3_finalize(ins_pat);
  sqlite3_finalize(ins_study);
  sqlite3_finalize(ins_series);
  sqlite3_finalize(ins_inst);
  sqlite3_close(db);
  free(schema);
  return rc;
}
