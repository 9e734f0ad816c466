"""The judge app's database schema: its tables and numbered migrations (SQLAlchemy Core).

What the rows mean and which rules they keep is :mod:`dmirl.judge.storage`'s to
say; this module only declares them. A schema change appends a migration to
:data:`MIGRATIONS`; an applied migration is never edited.
"""

from __future__ import annotations

import sqlalchemy as sa

__all__ = [
    "MIGRATIONS",
    "SCHEMA_VERSION",
    "metadata",
    "migrations_table",
    "config_table",
    "blobs_table",
    "trajectories_table",
    "judges_table",
    "admins_table",
    "sessions_table",
    "slots_table",
    "claims_log_table",
    "scores_table",
    "cant_judge_table",
    "audit_table",
    "submissions_table",
    "protocol_items_table",
    "practice_table",
    "judge_protocol_table",
    "open_seats_table",
    "state_table",
    "episodes_table",
    "ITEM_ORIGINS",
]

metadata = sa.MetaData()

migrations_table = sa.Table(
    "dmirl_schema_migrations", metadata,
    sa.Column("version", sa.Integer, primary_key=True, autoincrement=False),
    sa.Column("name", sa.Text, nullable=False),
    sa.Column("applied_at", sa.Double, nullable=False),
)
config_table = sa.Table(
    "dmirl_config", metadata,
    sa.Column("key", sa.String(100), primary_key=True),
    sa.Column("value", sa.Text, nullable=False),
)
blobs_table = sa.Table(
    "dmirl_blobs", metadata,
    sa.Column("name", sa.String(100), primary_key=True),
    sa.Column("data", sa.LargeBinary, nullable=False),
)
trajectories_table = sa.Table(
    "dmirl_trajectories", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=False),
    sa.Column("ext_id", sa.String(200), nullable=False, unique=True),
    sa.Column("states", sa.Text, nullable=False),  # JSON list of ints
    sa.Column("n_steps", sa.Integer, nullable=False),
    sa.Column("gold_score", sa.Double, nullable=True),  # reference score of a gold item
    sa.Column("created_at", sa.Double, nullable=False),
    # migration 4: where the item came from (ITEM_ORIGINS; None on older rows: "random")
    # and the number of the fit whose reward made it (learned / proposed items)
    sa.Column("origin", sa.String(20), nullable=True),
    sa.Column("fit_id", sa.Integer, nullable=True),
)
judges_table = sa.Table(
    "dmirl_judges", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("name", sa.Text, nullable=False),
    sa.Column("token_hash", sa.String(64), nullable=False, unique=True),
    sa.Column("created_at", sa.Double, nullable=False),
    sa.Column("params", sa.Text, nullable=False, default="{}"),  # PROLIFIC_PID & co (JSON)
    sa.Column("consent_at", sa.Double, nullable=True),
    sa.Column("revoked_at", sa.Double, nullable=True),  # migration 3
)
admins_table = sa.Table(
    "dmirl_admins", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("token_hash", sa.String(64), nullable=False, unique=True),
    sa.Column("created_at", sa.Double, nullable=False),
    sa.Column("revoked_at", sa.Double, nullable=True),  # migration 3
)
sessions_table = sa.Table(
    "dmirl_sessions", metadata,
    sa.Column("id_hash", sa.String(64), primary_key=True),
    sa.Column("judge_id", sa.Integer, sa.ForeignKey("dmirl_judges.id"), nullable=True),
    sa.Column("is_admin", sa.Boolean, nullable=False),
    sa.Column("csrf", sa.String(64), nullable=False),
    sa.Column("created_at", sa.Double, nullable=False),
    sa.Column("last_seen_at", sa.Double, nullable=True),  # migration 3: sliding expiry
    sa.Column("ended_at", sa.Double, nullable=True),  # migration 3: logout, revoke
)
slots_table = sa.Table(
    "dmirl_slots", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("trajectory_id", sa.Integer, sa.ForeignKey("dmirl_trajectories.id"),
              nullable=False),
    # 0 .. k-1 for ordinary trajectories; -judge_id for a judge's slot on a gold item
    sa.Column("slot_no", sa.Integer, nullable=False),
    sa.Column("judge_id", sa.Integer, sa.ForeignKey("dmirl_judges.id"), nullable=True),
    sa.Column("claim_id", sa.String(64), nullable=True),
    sa.Column("claimed_at", sa.Double, nullable=True),
    sa.Column("lease_expires_at", sa.Double, nullable=True),
    sa.Column("done_kind", sa.String(10), nullable=True),  # 'score' when scored
    sa.Column("done_id", sa.Integer, nullable=True),
    sa.UniqueConstraint("trajectory_id", "slot_no", name="uq_slot_no"),
    sa.UniqueConstraint("trajectory_id", "judge_id", name="uq_slot_judge"),
)
claims_log_table = sa.Table(
    "dmirl_claims", metadata,  # append-only history of every claim handed out
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("claim_id", sa.String(64), nullable=False, unique=True),
    sa.Column("judge_id", sa.Integer, nullable=False),
    sa.Column("trajectory_id", sa.Integer, nullable=False),
    sa.Column("slot_id", sa.Integer, nullable=False),
    sa.Column("claimed_at", sa.Double, nullable=False),
    sa.Column("lease_expires_at", sa.Double, nullable=False),
)
scores_table = sa.Table(
    "dmirl_scores", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("judge_id", sa.Integer, sa.ForeignKey("dmirl_judges.id"), nullable=False),
    sa.Column("trajectory_id", sa.Integer, sa.ForeignKey("dmirl_trajectories.id"),
              nullable=False),
    sa.Column("value", sa.Double, nullable=False),
    sa.Column("submitted_at", sa.Double, nullable=False),
    sa.Column("client_submission_id", sa.String(100), nullable=False),
    sa.Column("claim_id", sa.String(64), nullable=False),
    sa.UniqueConstraint("judge_id", "client_submission_id", name="uq_score_csid"),
)
cant_judge_table = sa.Table(
    "dmirl_cant_judge", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("judge_id", sa.Integer, sa.ForeignKey("dmirl_judges.id"), nullable=False),
    sa.Column("trajectory_id", sa.Integer, sa.ForeignKey("dmirl_trajectories.id"),
              nullable=False),
    sa.Column("submitted_at", sa.Double, nullable=False),
    sa.Column("client_submission_id", sa.String(100), nullable=False),
    sa.Column("claim_id", sa.String(64), nullable=False),
    sa.UniqueConstraint("judge_id", "client_submission_id", name="uq_cant_csid"),
)
audit_table = sa.Table(
    "dmirl_audit", metadata,  # undo (and any later edit kinds): never an update in place
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("judge_id", sa.Integer, nullable=False),
    sa.Column("kind", sa.String(20), nullable=False),  # 'undo'
    sa.Column("target_kind", sa.String(10), nullable=False),  # 'score' or 'cant'
    sa.Column("target_id", sa.Integer, nullable=False),
    sa.Column("at", sa.Double, nullable=False),
    sa.Column("client_submission_id", sa.String(100), nullable=False),
    sa.UniqueConstraint("target_kind", "target_id", "kind", name="uq_audit_target"),
)
submissions_table = sa.Table(
    "dmirl_submissions", metadata,  # idempotency: one row per client_submission_id
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("judge_id", sa.Integer, nullable=False),
    sa.Column("client_submission_id", sa.String(100), nullable=False),
    sa.Column("kind", sa.String(10), nullable=False),  # 'score', 'cant', 'undo'
    sa.Column("fingerprint", sa.Text, nullable=False),
    sa.Column("target_id", sa.Integer, nullable=True),
    sa.Column("ack", sa.Text, nullable=False),
    sa.Column("created_at", sa.Double, nullable=False),
    sa.UniqueConstraint("judge_id", "client_submission_id", name="uq_submission"),
)

# ------------------------------------------------- version 2: the study protocol
protocol_items_table = sa.Table(
    "dmirl_protocol_items", metadata,  # example walks (anchors) and practice walks
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("kind", sa.String(10), nullable=False),  # 'anchor' or 'practice'
    sa.Column("position", sa.Integer, nullable=False),  # order shown
    sa.Column("states", sa.Text, nullable=False),  # JSON list of ints
    sa.Column("reference", sa.Double, nullable=False),  # reference score on the scale
    sa.UniqueConstraint("kind", "position", name="uq_protocol_item"),
)
practice_table = sa.Table(
    "dmirl_practice", metadata,  # a practice walk handed to a judge, and its answer
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("judge_id", sa.Integer, sa.ForeignKey("dmirl_judges.id"), nullable=False),
    sa.Column("item_id", sa.Integer, sa.ForeignKey("dmirl_protocol_items.id"), nullable=False),
    sa.Column("task_id", sa.String(64), nullable=False, unique=True),  # opaque, like claims
    sa.Column("issued_at", sa.Double, nullable=False),
    sa.Column("value", sa.Double, nullable=True),  # the judge's answer, once
    sa.Column("answered_at", sa.Double, nullable=True),
    sa.Column("client_submission_id", sa.String(100), nullable=True),
    sa.UniqueConstraint("judge_id", "item_id", name="uq_practice_judge_item"),
)
judge_protocol_table = sa.Table(
    "dmirl_judge_protocol", metadata,  # per judge: qualification and the exit answer
    sa.Column("judge_id", sa.Integer, sa.ForeignKey("dmirl_judges.id"), primary_key=True,
              autoincrement=False),
    sa.Column("qualified", sa.Boolean, nullable=True),  # None until decided, then once
    sa.Column("decided_at", sa.Double, nullable=True),
    sa.Column("exit_answer", sa.Text, nullable=True),
    sa.Column("exit_at", sa.Double, nullable=True),
)
open_seats_table = sa.Table(
    "dmirl_open_seats", metadata,  # one row per participant who came by the open link
    sa.Column("seat", sa.Integer, primary_key=True, autoincrement=False),  # 1, 2, ...
    sa.Column("participant", sa.String(120), nullable=False, unique=True),  # PID or anon:...
    sa.Column("judge_id", sa.Integer, sa.ForeignKey("dmirl_judges.id"), nullable=False),
    sa.Column("created_at", sa.Double, nullable=False),
)
state_table = sa.Table(
    "dmirl_state", metadata,  # the study's mutable state, one row per key (migration 3)
    sa.Column("key", sa.String(100), primary_key=True),
    sa.Column("value", sa.Text, nullable=False),
    sa.Column("updated_at", sa.Double, nullable=False),
)

# ------------------------------------------------- version 4: episodes of any environment
#: What a study item can come from: a random walk or episode, the policy optimal for a
#: learned reward, a policy proposed to separate rewards, or a file (``judge import``).
ITEM_ORIGINS = ("random", "learned", "proposed", "imported")

episodes_table = sa.Table(
    "dmirl_episodes", metadata,  # an environment episode shown as video: what a judge sees
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    # the item it belongs to: a trajectory, or an example / practice item (one of the two)
    sa.Column("trajectory_id", sa.Integer, sa.ForeignKey("dmirl_trajectories.id"),
              nullable=True, unique=True),
    sa.Column("protocol_item_id", sa.Integer, sa.ForeignKey("dmirl_protocol_items.id"),
              nullable=True, unique=True),
    sa.Column("n_frames", sa.Integer, nullable=False),
    sa.Column("frame_format", sa.String(20), nullable=False),  # 'webp' (docs/judge.md)
    sa.Column("frames", sa.LargeBinary, nullable=False),  # packed frames (dmirl.judge.frames)
    sa.Column("observations", sa.LargeBinary, nullable=False),  # .npy (T + 1, *obs_shape)
    sa.Column("actions", sa.LargeBinary, nullable=True),  # .npy (T, *act_shape)
    sa.Column("rewards", sa.LargeBinary, nullable=True),  # .npy (T,)
    sa.Column("env_return", sa.Double, nullable=True),  # discounted environment return
    sa.Column("terminated", sa.Boolean, nullable=True),
)

_V1_TABLES = [config_table, blobs_table, trajectories_table, judges_table, admins_table,
              sessions_table, slots_table, claims_log_table, scores_table, cant_judge_table,
              audit_table, submissions_table]


def _migration_1(conn):
    metadata.create_all(conn, tables=_V1_TABLES)
    conn.execute(sa.text("CREATE INDEX ix_slots_open ON dmirl_slots (done_kind, trajectory_id)"))
    conn.execute(sa.text("CREATE INDEX ix_slots_judge ON dmirl_slots (judge_id, done_kind)"))
    conn.execute(sa.text("CREATE INDEX ix_scores_traj ON dmirl_scores (trajectory_id)"))
    conn.execute(sa.text("CREATE INDEX ix_scores_judge ON dmirl_scores (judge_id)"))
    conn.execute(sa.text("CREATE INDEX ix_cant_judge ON dmirl_cant_judge (judge_id)"))
    conn.execute(sa.text("CREATE INDEX ix_claims_judge ON dmirl_claims (judge_id, trajectory_id)"))
    conn.execute(sa.text("CREATE INDEX ix_submissions_judge ON dmirl_submissions "
                         "(judge_id, id)"))


_V2_TABLES = [protocol_items_table, practice_table, judge_protocol_table, open_seats_table]


def _migration_2(conn):
    metadata.create_all(conn, tables=_V2_TABLES)
    conn.execute(sa.text("CREATE INDEX ix_practice_judge ON dmirl_practice (judge_id, id)"))


#: Columns migration 3 adds to tables of version 1 (absent there on a database made
#: by an older dmirl; present when migration 1 ran with this module's tables).
_V3_COLUMNS = {"dmirl_judges": [("revoked_at", "DOUBLE PRECISION")],
               "dmirl_admins": [("revoked_at", "DOUBLE PRECISION")],
               "dmirl_sessions": [("last_seen_at", "DOUBLE PRECISION"),
                                  ("ended_at", "DOUBLE PRECISION")]}


def _migration_3(conn):
    """Operations: the mutable state table (study state, calibration mode, the refit's
    result and lease), revocations and session ends. Independent of migration 2."""
    metadata.create_all(conn, tables=[state_table])
    inspector = sa.inspect(conn)
    for table, columns in _V3_COLUMNS.items():
        have = {c["name"] for c in inspector.get_columns(table)}
        for name, sql_type in columns:
            if name not in have:
                conn.execute(sa.text(f"ALTER TABLE {table} ADD COLUMN {name} {sql_type}"))
    conn.execute(sa.text("CREATE INDEX ix_sessions_judge ON dmirl_sessions (judge_id)"))


_V4_COLUMNS = {"dmirl_trajectories": [("origin", "VARCHAR(20)"), ("fit_id", "INTEGER")]}


def _migration_4(conn):
    """Episodes of any environment (frames and what the environment recorded) and the
    origin of every item (what made it, and from which fit)."""
    inspector = sa.inspect(conn)
    for table, columns in _V4_COLUMNS.items():
        have = {c["name"] for c in inspector.get_columns(table)}
        for name, sql_type in columns:
            if name not in have:
                conn.execute(sa.text(f"ALTER TABLE {table} ADD COLUMN {name} {sql_type}"))
    metadata.create_all(conn, tables=[episodes_table])


#: Numbered migrations ``(version, name, function(connection))``, applied in order.
#: A new schema change appends an entry; an applied entry is never edited.
MIGRATIONS = [
    (1, "initial schema", _migration_1),
    (2, "study protocol", _migration_2),
    (3, "operations", _migration_3),
    (4, "episodes and item origins", _migration_4),
]
SCHEMA_VERSION = MIGRATIONS[-1][0]
