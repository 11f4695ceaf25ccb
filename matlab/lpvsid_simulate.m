function yhat = lpvsid_simulate(model, u, mu, varargin)
%LPVSID_SIMULATE Simulate a model's noise-free outputs.
%
%   YHAT = LPVSID_SIMULATE(MODEL, U, MU, 'Name', Value, ...) simulates
%   MODEL (a struct as lpvsid_identify returns it, or any struct with the
%   PBSID toolbox's A = [A1 ... Am], B, C, D, K and m) from the inputs U and
%   scheduling MU (samples x channels; MU = [] for an LTI model), as
%   `lpvsid simulate` does. YHAT is samples x outputs.
%
%   Options (the names of `lpvsid simulate`'s flags without the dashes):
%     'x0'   'zero' (default) or a file of n numbers (the initial state)
%   Errors of the binary are MATLAB errors (lpvsid:cli) with its message.
%
%   See also LPVSID_IDENTIFY, LPVSID_VALIDATE.
if nargin < 2
  error('lpvsid:usage', 'lpvsid: usage: yhat = lpvsid_simulate(model, u, mu, ''Name'', Value, ...)');
end
if nargin < 3
  mu = [];
end
[args, p] = lpvsid_options(varargin, {'model', 'data', 'out'});
if ~isempty(fieldnames(p))
  error('lpvsid:options', 'lpvsid: options model, data and out are set by lpvsid_simulate itself');
end
if iscell(u)
  error('lpvsid:data', 'lpvsid: lpvsid_simulate takes one record (matrices, not cell arrays)');
end
[dir, cleanup] = lpvsid_scratch(); %#ok<ASGLU>
file = lpvsid_write_model(model, dir);
if isempty(u)
  rows = size(mu, 1);
else
  rows = size(u, 1);
end
l = size(model.C, 1);
% No outputs are measured: zeros stand in for them, as the simulation
% does not read them.
data = lpvsid_write_data(dir, 'data', u, zeros(rows, l), mu);
out = fullfile(dir, 'yhat.csv');
lpvsid_call([{'simulate', '--model', file}, data, args, {'--out', out}]);
yhat = dlmread(out, ',', 1, 0);
end
