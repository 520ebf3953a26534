//! Column tables and their deterministic Parquet form.
//!
//! A `Table` is a list of named, typed columns with a unit (and optionally a description)
//! each, and file-level key-value metadata. Written as Parquet with a fixed `created_by`,
//! zstd at a fixed level and no timestamps, the same table always gives the same bytes; a
//! column's unit and description travel in its Arrow field metadata (`unit`, `description`).
//!
//! Missing values are Parquet NULLs, so that SQL aggregates skip them: a NaN in an `f64`
//! column and an empty string in a `str` column are written as NULL and read back as NaN and
//! "" (the in-memory forms the analysis code uses for "missing").

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use arrow_array::{
    Array, ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use serde::{Deserialize, Serialize};

/// Metadata keys starting with this are the pipeline's provenance of a stored file (its
/// stage kind, key, parameters): not data, so not in [`Table::data_hash`], and not shown to
/// a stage that reads the table.
pub const PROVENANCE: &str = "memjam.";

/// The values of one column.
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    F64(Vec<f64>),
    I64(Vec<i64>),
    U64(Vec<u64>),
    Bool(Vec<bool>),
    Str(Vec<String>),
}

impl Values {
    pub fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::I64(v) => v.len(),
            Values::U64(v) => v.len(),
            Values::Bool(v) => v.len(),
            Values::Str(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn type_name(&self) -> &'static str {
        match self {
            Values::F64(_) => "f64",
            Values::I64(_) => "i64",
            Values::U64(_) => "u64",
            Values::Bool(_) => "bool",
            Values::Str(_) => "str",
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    pub name: String,
    /// SI unit, or "1" for dimensionless quantities and counts.
    pub unit: String,
    /// What the column holds, for a reader of the file (empty: not described).
    pub description: String,
    pub values: Values,
}

/// Name, type and unit of a column, as the manifest records them.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ColumnSchema {
    pub name: String,
    #[serde(rename = "type")]
    pub ty: String,
    pub unit: String,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    pub columns: Vec<Column>,
    /// File-level key-value metadata (the stage's provenance, a state's box).
    pub meta: BTreeMap<String, String>,
}

#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("table: column '{column}' has {len} rows, the table has {rows}")]
    Ragged {
        column: String,
        len: usize,
        rows: usize,
    },
    #[error("table: duplicate column '{0}'")]
    Duplicate(String),
    #[error("table: no column '{0}'")]
    Missing(String),
    #[error("table: column '{column}' is {found}, expected {expected}")]
    WrongType {
        column: String,
        found: String,
        expected: &'static str,
    },
    #[error("parquet: {0}")]
    Parquet(String),
}

impl Table {
    pub fn new() -> Table {
        Table::default()
    }

    /// Adds a column (builder style).
    pub fn with(mut self, name: &str, unit: &str, values: Values) -> Table {
        self.columns.push(Column {
            name: name.to_string(),
            unit: unit.to_string(),
            description: String::new(),
            values,
        });
        self
    }

    /// Describes columns by name; a name the table does not have is a programming error.
    pub fn describe(mut self, descriptions: &[(&str, &str)]) -> Table {
        for (name, text) in descriptions {
            match self.columns.iter_mut().find(|c| c.name == *name) {
                Some(c) => c.description = text.to_string(),
                None => panic!("describe: no column '{name}'"),
            }
        }
        self
    }

    /// Sets one file-level metadata entry (builder style).
    pub fn meta(mut self, key: &str, value: impl Into<String>) -> Table {
        self.meta.insert(key.to_string(), value.into());
        self
    }

    pub fn f64(self, name: &str, unit: &str, v: Vec<f64>) -> Table {
        self.with(name, unit, Values::F64(v))
    }

    pub fn u64(self, name: &str, unit: &str, v: Vec<u64>) -> Table {
        self.with(name, unit, Values::U64(v))
    }

    pub fn i64(self, name: &str, unit: &str, v: Vec<i64>) -> Table {
        self.with(name, unit, Values::I64(v))
    }

    pub fn bool(self, name: &str, v: Vec<bool>) -> Table {
        self.with(name, "1", Values::Bool(v))
    }

    pub fn str(self, name: &str, v: Vec<String>) -> Table {
        self.with(name, "1", Values::Str(v))
    }

    /// The table without its provenance metadata (what a stage reading it may see).
    pub fn without_provenance(mut self) -> Table {
        self.meta.retain(|k, _| !k.starts_with(PROVENANCE));
        self
    }

    /// blake3 of what the table holds, independent of the file encoding: column names,
    /// types, units, descriptions and values (every NaN alike, as the file stores NULL),
    /// and the metadata that is not provenance.
    pub fn data_hash(&self) -> String {
        let mut h = blake3::Hasher::new();
        let text = |h: &mut blake3::Hasher, s: &str| {
            h.update(&(s.len() as u64).to_le_bytes());
            h.update(s.as_bytes());
        };
        h.update(b"memjam-table-v1\0");
        h.update(&(self.columns.len() as u64).to_le_bytes());
        for c in &self.columns {
            text(&mut h, &c.name);
            text(&mut h, c.values.type_name());
            text(&mut h, &c.unit);
            text(&mut h, &c.description);
            h.update(&(c.values.len() as u64).to_le_bytes());
            match &c.values {
                Values::F64(v) => v.iter().for_each(|x| {
                    let x = if x.is_nan() { f64::NAN } else { *x };
                    h.update(&x.to_bits().to_le_bytes());
                }),
                Values::I64(v) => v.iter().for_each(|x| {
                    h.update(&x.to_le_bytes());
                }),
                Values::U64(v) => v.iter().for_each(|x| {
                    h.update(&x.to_le_bytes());
                }),
                Values::Bool(v) => v.iter().for_each(|x| {
                    h.update(&[*x as u8]);
                }),
                Values::Str(v) => v.iter().for_each(|x| text(&mut h, x)),
            }
        }
        for (k, v) in self.meta.iter().filter(|(k, _)| !k.starts_with(PROVENANCE)) {
            text(&mut h, k);
            text(&mut h, v);
        }
        h.finalize().to_hex().to_string()
    }

    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.values.len())
    }

    pub fn column(&self, name: &str) -> Result<&Column, TableError> {
        self.columns
            .iter()
            .find(|c| c.name == name)
            .ok_or_else(|| TableError::Missing(name.to_string()))
    }

    pub fn get_f64(&self, name: &str) -> Result<&[f64], TableError> {
        match &self.column(name)?.values {
            Values::F64(v) => Ok(v),
            other => Err(wrong(name, other, "f64")),
        }
    }

    pub fn get_u64(&self, name: &str) -> Result<&[u64], TableError> {
        match &self.column(name)?.values {
            Values::U64(v) => Ok(v),
            other => Err(wrong(name, other, "u64")),
        }
    }

    pub fn get_i64(&self, name: &str) -> Result<&[i64], TableError> {
        match &self.column(name)?.values {
            Values::I64(v) => Ok(v),
            other => Err(wrong(name, other, "i64")),
        }
    }

    pub fn get_bool(&self, name: &str) -> Result<&[bool], TableError> {
        match &self.column(name)?.values {
            Values::Bool(v) => Ok(v),
            other => Err(wrong(name, other, "bool")),
        }
    }

    pub fn get_str(&self, name: &str) -> Result<&[String], TableError> {
        match &self.column(name)?.values {
            Values::Str(v) => Ok(v),
            other => Err(wrong(name, other, "str")),
        }
    }

    pub fn schema(&self) -> Vec<ColumnSchema> {
        self.columns
            .iter()
            .map(|c| ColumnSchema {
                name: c.name.clone(),
                ty: c.values.type_name().to_string(),
                unit: c.unit.clone(),
            })
            .collect()
    }

    fn check(&self) -> Result<(), TableError> {
        let rows = self.rows();
        let mut seen = std::collections::HashSet::new();
        for c in &self.columns {
            if !seen.insert(&c.name) {
                return Err(TableError::Duplicate(c.name.clone()));
            }
            if c.values.len() != rows {
                return Err(TableError::Ragged {
                    column: c.name.clone(),
                    len: c.values.len(),
                    rows,
                });
            }
        }
        Ok(())
    }

    /// The deterministic Parquet bytes of the table.
    pub fn to_parquet(&self) -> Result<Vec<u8>, TableError> {
        self.check()?;
        let fields: Vec<Field> = self
            .columns
            .iter()
            .map(|c| {
                let ty = match c.values {
                    Values::F64(_) => DataType::Float64,
                    Values::I64(_) => DataType::Int64,
                    Values::U64(_) => DataType::UInt64,
                    Values::Bool(_) => DataType::Boolean,
                    Values::Str(_) => DataType::Utf8,
                };
                let mut meta = HashMap::from([("unit".to_string(), c.unit.clone())]);
                if !c.description.is_empty() {
                    meta.insert("description".to_string(), c.description.clone());
                }
                Field::new(&c.name, ty, nullable(&c.values)).with_metadata(meta)
            })
            .collect();
        // The file's key-value metadata goes into the Arrow schema too: pyarrow's
        // read_table / read_schema, pandas' attrs and datasets read it from there (arrow
        // writes schema metadata in sorted key order, so the bytes stay deterministic).
        let schema = Arc::new(
            Schema::new(fields).with_metadata(
                self.meta
                    .clone()
                    .into_iter()
                    .collect::<HashMap<String, String>>(),
            ),
        );
        let arrays: Vec<ArrayRef> = self
            .columns
            .iter()
            .map(|c| -> ArrayRef {
                match &c.values {
                    Values::F64(v) => Arc::new(
                        v.iter()
                            .map(|x| (!x.is_nan()).then_some(*x))
                            .collect::<Float64Array>(),
                    ),
                    Values::I64(v) => Arc::new(Int64Array::from(v.clone())),
                    Values::U64(v) => Arc::new(UInt64Array::from(v.clone())),
                    Values::Bool(v) => Arc::new(BooleanArray::from(v.clone())),
                    Values::Str(v) => Arc::new(
                        v.iter()
                            .map(|x| (!x.is_empty()).then_some(x.as_str()))
                            .collect::<StringArray>(),
                    ),
                }
            })
            .collect();
        let batch = if arrays.is_empty() {
            RecordBatch::new_empty(schema.clone())
        } else {
            RecordBatch::try_new(schema.clone(), arrays).map_err(pq)?
        };
        let props = WriterProperties::builder()
            .set_created_by("memjam".to_string())
            .set_compression(Compression::ZSTD(ZstdLevel::try_new(3).map_err(pq)?))
            .set_statistics_enabled(EnabledStatistics::Chunk)
            .set_key_value_metadata((!self.meta.is_empty()).then(|| {
                self.meta
                    .iter()
                    .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
                    .collect()
            }))
            .build();
        let mut buf = Vec::new();
        let mut w = ArrowWriter::try_new(&mut buf, schema, Some(props)).map_err(pq)?;
        w.write(&batch).map_err(pq)?;
        w.close().map_err(pq)?;
        Ok(buf)
    }

    pub fn from_parquet(bytes: &[u8]) -> Result<Table, TableError> {
        let builder =
            ParquetRecordBatchReaderBuilder::try_new(bytes::Bytes::copy_from_slice(bytes))
                .map_err(pq)?;
        // The writer's own entries (the Arrow schema) are not the table's metadata.
        let meta: BTreeMap<String, String> = builder
            .metadata()
            .file_metadata()
            .key_value_metadata()
            .into_iter()
            .flatten()
            .filter(|kv| kv.key != "ARROW:schema")
            .map(|kv| (kv.key.clone(), kv.value.clone().unwrap_or_default()))
            .collect();
        let reader = builder.build().map_err(pq)?;
        let mut batches = Vec::new();
        for b in reader {
            batches.push(b.map_err(pq)?);
        }
        let schema = match batches.first() {
            Some(b) => b.schema(),
            None => {
                let builder =
                    ParquetRecordBatchReaderBuilder::try_new(bytes::Bytes::copy_from_slice(bytes))
                        .map_err(pq)?;
                builder.schema().clone()
            }
        };
        let mut columns = Vec::new();
        for (k, field) in schema.fields().iter().enumerate() {
            let unit = field
                .metadata()
                .get("unit")
                .cloned()
                .unwrap_or_else(|| "1".into());
            let values = match field.data_type() {
                DataType::Float64 => {
                    Values::F64(collect::<Float64Array, _>(&batches, k, |a, i| {
                        if a.is_null(i) {
                            f64::NAN
                        } else {
                            a.value(i)
                        }
                    })?)
                }
                DataType::Int64 => {
                    Values::I64(collect::<Int64Array, _>(&batches, k, |a, i| a.value(i))?)
                }
                DataType::UInt64 => {
                    Values::U64(collect::<UInt64Array, _>(&batches, k, |a, i| a.value(i))?)
                }
                DataType::Boolean => {
                    Values::Bool(collect::<BooleanArray, _>(&batches, k, |a, i| a.value(i))?)
                }
                DataType::Utf8 => Values::Str(collect::<StringArray, _>(&batches, k, |a, i| {
                    if a.is_null(i) {
                        String::new()
                    } else {
                        a.value(i).to_string()
                    }
                })?),
                other => {
                    return Err(TableError::Parquet(format!(
                        "unsupported column type {other}"
                    )))
                }
            };
            let description = field
                .metadata()
                .get("description")
                .cloned()
                .unwrap_or_default();
            columns.push(Column {
                name: field.name().clone(),
                unit,
                description,
                values,
            });
        }
        Ok(Table { columns, meta })
    }
}

/// Only the types that have a "missing" form may hold NULLs (a NULL count or flag would
/// have no in-memory value to come back as).
fn nullable(v: &Values) -> bool {
    matches!(v, Values::F64(_) | Values::Str(_))
}

fn collect<A: Array + 'static, T>(
    batches: &[RecordBatch],
    k: usize,
    get: impl Fn(&A, usize) -> T,
) -> Result<Vec<T>, TableError> {
    let mut out = Vec::new();
    for b in batches {
        let a = b
            .column(k)
            .as_any()
            .downcast_ref::<A>()
            .ok_or_else(|| TableError::Parquet("column type mismatch".into()))?;
        out.extend((0..a.len()).map(|i| get(a, i)));
    }
    Ok(out)
}

fn wrong(name: &str, v: &Values, expected: &'static str) -> TableError {
    TableError::WrongType {
        column: name.to_string(),
        found: v.type_name().to_string(),
        expected,
    }
}

fn pq(e: impl std::fmt::Display) -> TableError {
    TableError::Parquet(e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        Table::new()
            .f64("x", "m", vec![1.5, -2.0, 3.25])
            .u64("n", "1", vec![1, 2, 3])
            .i64("k", "1", vec![-1, 0, 1])
            .bool("ok", vec![true, false, true])
            .str("label", vec!["a".into(), "b".into(), "c".into()])
    }

    #[test]
    fn round_trips_with_units_and_fixed_bytes() {
        let t = sample();
        let a = t.to_parquet().unwrap();
        let b = t.to_parquet().unwrap();
        assert_eq!(a, b, "deterministic bytes");
        assert!(
            !a.windows(10).any(|w| w == b"parquet-rs"),
            "no library version in the file"
        );
        let back = Table::from_parquet(&a).unwrap();
        assert_eq!(back, t);
        assert_eq!(back.column("x").unwrap().unit, "m");
    }

    #[test]
    fn missing_values_are_nulls_and_metadata_travels() {
        let t = Table::new()
            .f64("x", "m", vec![1.0, f64::NAN, 3.0])
            .str("s", vec!["a".into(), String::new(), "c".into()])
            .describe(&[("x", "a length")])
            .meta("memjam.kind", "toy")
            .meta("state.step", "7");
        let bytes = t.to_parquet().unwrap();
        let reader =
            ParquetRecordBatchReaderBuilder::try_new(bytes::Bytes::copy_from_slice(&bytes))
                .unwrap();
        let kv = reader
            .metadata()
            .file_metadata()
            .key_value_metadata()
            .unwrap();
        assert!(kv
            .iter()
            .any(|k| k.key == "memjam.kind" && k.value.as_deref() == Some("toy")));
        let batch = reader.build().unwrap().next().unwrap().unwrap();
        assert_eq!(batch.column(0).null_count(), 1, "NaN is written as NULL");
        assert_eq!(batch.column(1).null_count(), 1, "\"\" is written as NULL");
        assert_eq!(
            batch.schema().field(0).metadata()["description"],
            "a length"
        );
        let back = Table::from_parquet(&bytes).unwrap();
        assert!(back.get_f64("x").unwrap()[1].is_nan());
        assert_eq!(back.get_str("s").unwrap()[1], "");
        assert_eq!(back.meta["memjam.kind"], "toy");
        assert_eq!(back.column("x").unwrap().description, "a length");
        assert_eq!(
            back.data_hash(),
            t.data_hash(),
            "NULL comes back as the same data"
        );
        let with_provenance = t.clone().meta("memjam.key", "k");
        assert_eq!(with_provenance.data_hash(), t.data_hash());
        assert_eq!(
            with_provenance.without_provenance().meta,
            t.clone().without_provenance().meta
        );
        assert!(!t
            .clone()
            .without_provenance()
            .meta
            .contains_key("memjam.kind"));
        assert_ne!(t.clone().meta("state.step", "1").data_hash(), t.data_hash());
        let mut changed = t.clone();
        changed.columns[0].description = "another".into();
        assert_ne!(changed.data_hash(), t.data_hash());
    }

    #[test]
    fn rejects_ragged_and_duplicate_columns() {
        let ragged = Table::new().f64("x", "m", vec![1.0]).f64("y", "m", vec![]);
        assert!(matches!(
            ragged.to_parquet(),
            Err(TableError::Ragged { .. })
        ));
        let dup = Table::new()
            .f64("x", "m", vec![1.0])
            .f64("x", "m", vec![2.0]);
        assert!(matches!(dup.to_parquet(), Err(TableError::Duplicate(_))));
        assert!(matches!(
            sample().get_u64("x"),
            Err(TableError::WrongType { .. })
        ));
    }
}
